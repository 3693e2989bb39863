# The writer: the one mugshotd that accepts AddView/Delete, with the SQLite
# database on a PersistentVolume. One replica by design: SQLite has one
# writer, and the read replicas (replicas.yaml) follow this pod's WatchViews
# stream. Clients that write use mugshot-writer-0.mugshot-writer:50051.
apiVersion: v1
kind: Service
metadata:
  name: mugshot-writer
  labels:
    app.kubernetes.io/name: mugshot
    app.kubernetes.io/component: writer
spec:
  # Headless: gives the pod the stable name mugshot-writer-0.mugshot-writer.
  clusterIP: None
  selector:
    app.kubernetes.io/name: mugshot
    app.kubernetes.io/component: writer
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: grpc
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: mugshot-writer
  labels:
    app.kubernetes.io/name: mugshot
    app.kubernetes.io/component: writer
spec:
  serviceName: mugshot-writer
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: mugshot
      app.kubernetes.io/component: writer
  template:
    metadata:
      labels:
        app.kubernetes.io/name: mugshot
        app.kubernetes.io/component: writer
    spec:
      # mugshotd drains in-flight calls for --shutdown-grace-s on SIGTERM.
      terminationGracePeriodSeconds: 20
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001  # makes the volume writable by the mugshot user
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: mugshotd
          image: localhost/mugshot:latest
          imagePullPolicy: IfNotPresent
          args:
            - --db
            - /data/mugshot.db
            - --listen
            - 0.0.0.0:50051
            - --workers
            - "2"
            - --shutdown-grace-s
            - "10"
          ports:
            - name: grpc
              containerPort: 50051
          # Native gRPC probes (Kubernetes >= 1.24) call grpc.health.v1.
          startupProbe:
            grpc:
              port: 50051
            periodSeconds: 2
            failureThreshold: 60  # loading a large model set takes time
          readinessProbe:
            grpc:
              port: 50051
            periodSeconds: 5
            timeoutSeconds: 3
          livenessProbe:
            grpc:
              port: 50051
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 3
          resources:
            requests:
              cpu: 500m
              memory: 512Mi
            limits:
              cpu: "2"
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: data
              mountPath: /data
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: tmp
          emptyDir:
            medium: Memory
            sizeLimit: 64Mi
  volumeClaimTemplates:
    - metadata:
        name: data
        labels:
          app.kubernetes.io/name: mugshot
          app.kubernetes.io/component: writer
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 2Gi
